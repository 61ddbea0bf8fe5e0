/* Version symbol of the synthetic-scene library. */
const char* ravven_tag_sim_version(void) { return "0.1.0"; }
