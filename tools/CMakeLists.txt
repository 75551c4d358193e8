# Example and experiment programs.
# --- examples (issue 2) ---
# --- experiment (issue 3) ---
