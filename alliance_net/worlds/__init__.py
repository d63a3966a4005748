"""World descriptions shared by the world server and the agents: files, body types."""
