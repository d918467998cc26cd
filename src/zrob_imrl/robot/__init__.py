"""Robot drivers: ``can`` (host streams CubeMars MIT-mode setpoints), ``serial`` (an
Arduino hosts the trajectory functions), ``sim`` (a simulated AK motor on a python-can
bus).  Importing this package imports neither python-can nor pyserial."""
