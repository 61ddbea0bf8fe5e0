/* Version symbol of the tools library. */
const char* ravven_tag_tools_version(void) { return "0.1.0"; }
