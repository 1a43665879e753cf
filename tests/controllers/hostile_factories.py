"""Plug-in controllers that misbehave in every way a user's code can (imported by name, as a user's would be)."""

from __future__ import annotations

import sys
import time

import numpy as np


def raising(params, dt):
    raise ZeroDivisionError("a bug in the factory")


def a_string(params, dt):
    return "not a controller"


def a_dict(params, dt):
    return {"reset": None}


def a_generator(params, dt):
    yield None


def recursing(params, dt):
    return recursing(params, dt)


def out_of_memory(params, dt):
    raise MemoryError


def exiting(params, dt):
    sys.exit(3)


def printing(params, dt):
    print("hello from the factory")
    return Misbehaving("print")


class Misbehaving:
    """A controller whose call does one bad thing (``how``) at its second sample; balanced until then."""

    def __init__(self, how: str) -> None:
        self.how, self.calls = how, 0

    def reset(self) -> None:
        if self.how == "reset":
            raise RuntimeError("reset is broken")
        self.calls = 0

    def __call__(self, t, y):
        self.calls += 1
        if self.calls >= 2:
            if self.how == "raise":
                raise ValueError("bad sample")
            if self.how == "exit":
                sys.exit(3)
            if self.how == "recurse":
                return self(t, y)
            if self.how == "print":
                print("tau please")
            if self.how == "hang":
                while True:
                    time.sleep(0.01)
            if self.how == "string":
                return "tau"
        return np.zeros(2)


def call_raises(params, dt):
    return Misbehaving("raise")


def call_exits(params, dt):
    return Misbehaving("exit")


def call_recurses(params, dt):
    return Misbehaving("recurse")


def call_hangs(params, dt):
    return Misbehaving("hang")


def call_returns_a_string(params, dt):
    return Misbehaving("string")


def reset_raises(params, dt):
    return Misbehaving("reset")
