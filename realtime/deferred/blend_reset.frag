// Drawn with blend (ZERO, ONE, ZERO, ZERO) over the BLEND layers' target: keeps its rgb and sets its coverage
// (alpha) to 0, before the next term of the layers is composited into it (a clear would clear the rgb too).
out vec4 frag_color;
void main() {
    frag_color = vec4(0.0);
}
