# Observe the 11-d state vector.
name: state
