"""Onboard capture scoring: blur, glare and exposure."""
