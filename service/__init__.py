"""The armplan service: command line, demo and (over zenoh) the planning service."""
