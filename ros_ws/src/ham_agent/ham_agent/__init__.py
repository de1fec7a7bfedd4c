"""Haptic Attention Model agent."""
