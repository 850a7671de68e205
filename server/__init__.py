"""The flycore server: the FastAPI REST API, the viser viewer and the session process
(installed as `flycore_server`)."""
