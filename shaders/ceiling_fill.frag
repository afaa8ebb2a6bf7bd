// Ceiling of the full-screen passes (renderer/tools/throughput.py): a constant into an rgba32f target.
out vec4 outValue;
void main() { outValue = vec4(1.0, 0.5, 0.25, 1.0); }
