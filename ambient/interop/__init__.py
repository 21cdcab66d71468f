"""Bridges to other libraries, each importing its library lazily."""
