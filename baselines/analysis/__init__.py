"""``cobot analyse``: held-out learning curves, paired tests between evaluations, diagnoses of failing
policies.
"""
