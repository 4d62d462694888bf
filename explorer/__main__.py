"""``python -m explorer [FILE.toml] [--host 127.0.0.1] [--port 8080] [--no-envmap]``."""

from .cli import main

if __name__ == "__main__":
    main()
