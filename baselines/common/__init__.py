"""Shared pieces of the ``cobot`` commands: argument types and the parser class, options generated
from config dataclasses, optional extras.
"""
