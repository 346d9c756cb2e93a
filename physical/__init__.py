"""Physical layer: space-time clutter, adaptive weights, detectors (paper Sec. V, DESIGN §3)."""
