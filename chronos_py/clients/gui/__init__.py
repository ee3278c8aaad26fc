"""The participant client (``chronos-client``): input devices, the 40 Hz hand publisher, the
screen model and renderer (pygame-ce), and the Zenoh link to the server.

Installs with the ``client`` extra only (zenoh, pygame-ce): nothing here imports torch.
Submodules are imported explicitly (``from chronos_py.clients.gui.input_devices import ...``).
"""
