"""PyBullet digital twin of the Neves & Angélico reaction-wheel unicycle."""

__version__ = "0.1.0"
