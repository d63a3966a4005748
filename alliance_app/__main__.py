from alliance_app.cli import app

app(prog_name="alliance")
