"""The console backend (FastAPI app, routers, job runner, viser view).

The backend is built over the `polybot` library; it arrives with the console issue. The library
never imports this package.
"""
