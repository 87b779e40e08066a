"""test.support: helpers the tests share: the probe node, graph fixtures, DDS isolation."""
