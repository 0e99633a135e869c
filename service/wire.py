"""The base of every message of the service."""

from pydantic import BaseModel, ConfigDict


class WireModel(BaseModel):
    """A message: a pydantic model whose validator and schema are built on first use.

    Importing the protocol builds none of them, so a client that sends plan requests pays only
    for the messages it uses.
    """

    model_config = ConfigDict(defer_build=True)
