"""The operator's console: a web page over a site's Zenoh traffic (see console/service.py).

Pure parts (accounts, view model, client protocol, event store, metrics text) are separate
from the web and Zenoh shell in ``service.py``.
"""
