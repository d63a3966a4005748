"""Test doubles and in-process harnesses shipped with the library."""
