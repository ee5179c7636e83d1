import sys

from .cli import main

if __name__ == "__main__":  # ``python -m geosparse``; importing the module (doctest collection) runs nothing
    sys.exit(main())
