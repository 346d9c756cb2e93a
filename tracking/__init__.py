"""Tracking layer: measurements, Kalman filters, association, track management (DESIGN §4)."""
