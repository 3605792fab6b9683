# Name and shape of one parameter tensor inside a flat float32 buffer.
string name                   # e.g. "net.0.weight"
uint32[] shape                # e.g. [64, 14]
