"""Raibert's three-part controller, the scheduled gains and when they apply, and the gain policies."""
