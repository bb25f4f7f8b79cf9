"""Household object library and user-mesh import (millimetres, grams)."""
