"""The world server process: pymunk physics, sensor frames and effectors of the arena."""
