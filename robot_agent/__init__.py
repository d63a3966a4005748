"""The robot agent process: one per robot, the decision core attached to a body."""
