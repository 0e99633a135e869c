"""The armplan planning service over zenoh: protocol, keys, sessions, workers and router."""
