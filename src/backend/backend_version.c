/* Version symbol of the back-end library (stages 6-8). */
const char* ravven_tag_backend_version(void) { return "0.1.0"; }
