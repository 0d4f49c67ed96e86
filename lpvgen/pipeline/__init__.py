"""``design()``: the stages from a spec to a certified Design, their retries and the failure reasons."""
