from clhbvs.cli import app

app()
