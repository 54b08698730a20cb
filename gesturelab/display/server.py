"""A Jupyter server option for the workbench: kernel websockets without Nagle's delay.

jupyter_server never calls ``set_nodelay(True)`` on its kernel websockets, so
the operating system holds each small message back (Nagle's algorithm)
until the browser acknowledges the one before, and browsers acknowledge
late (delayed ACK, about 40 ms on Linux). A widget reply to a pen-up is a
burst of small messages, so it waits for that every time. Start JupyterLab
with::

    jupyter lab --ServerApp.kernel_websocket_connection_class=\
gesturelab.display.server.NoDelayKernelWebsocketConnection

and each message leaves as soon as it is written. Nothing else changes.
"""

from __future__ import annotations

from jupyter_server.services.kernels.connection.channels import ZMQChannelsWebsocketConnection

__all__ = ["SERVER_OPTION", "NoDelayKernelWebsocketConnection"]


class NoDelayKernelWebsocketConnection(ZMQChannelsWebsocketConnection):
    """jupyter_server's kernel websocket connection, with TCP_NODELAY on the socket."""

    def connect(self):
        # The handler's stream exists once the websocket is open (connect
        # is called from the handler's open()).
        self.websocket_handler.set_nodelay(True)
        return super().connect()


#: The command-line option that selects it.
SERVER_OPTION = (
    "--ServerApp.kernel_websocket_connection_class="
    f"{NoDelayKernelWebsocketConnection.__module__}.{NoDelayKernelWebsocketConnection.__name__}"
)
