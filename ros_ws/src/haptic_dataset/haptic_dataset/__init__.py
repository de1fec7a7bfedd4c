"""The haptic-glance dataset: format, loader, lookup, plots."""
