"""Clients of the armplan service."""
