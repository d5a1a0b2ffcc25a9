"""Figures, Table I and comparisons: they read run directories only and never re-simulate."""
