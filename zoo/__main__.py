"""``python -m hdt_agent.zoo``: see :mod:`hdt_agent.zoo.cli`."""

from hdt_agent.zoo.cli import main

if __name__ == "__main__":
    main()
