"""Synthetic phantom cohorts: raw recordings that look and behave like real robotic lower-back sweeps."""
