"""Deployment assets: systemd units, install script, example configs."""
