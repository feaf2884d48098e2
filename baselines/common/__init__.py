"""Shared pieces of the ``cobot`` commands: argument types and the parser class, optional extras.
"""
