"""The chaos controller: fault-injection scenarios, their expectations and verdicts."""
