"""``cobot evaluate``: the plan (rows x policies), seeded episodes over a process pool, tables and
figures.
"""
