"""Deployment of learned policies on the robot over Zenoh, recorded to MCAP (to come)."""
