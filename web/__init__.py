"""The front page (static HTML/CSS/JS, no build step), installed as `flycore_server.web`."""
