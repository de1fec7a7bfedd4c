"""The cached haptic-glance task (the shipped dataset) as Gymnasium environments.

`import ham_agent.envs` registers them, with the live one, as HapticGlance-v0.
"""
