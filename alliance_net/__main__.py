from alliance_net.cli import app

app(prog_name="alliance")
