# One frame of an inline batch request.
uint64 seq
float32[] xyz
