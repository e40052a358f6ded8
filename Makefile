# One entry point for users and CI. `make test` sets everything up from a fresh clone.
VENV      := .venv
PY        := $(VENV)/bin/python
VULKAN    := .vulkan
STAMP     := $(VENV)/.installed

.PHONY: setup test demo datasets clean

setup: $(STAMP) $(VULKAN)/lvp_icd.json

$(STAMP): pyproject.toml
	@python_bin=$$(bash scripts/find_python.sh) || exit 1; \
	  echo "using $$python_bin"; \
	  [ -x $(PY) ] || "$$python_bin" -m venv $(VENV)
	$(PY) -m pip install --upgrade -q "pip>=24"
	$(PY) -m pip install -q -e ".[test]"
	@touch $@

# CPU Vulkan for ManiSkill when the machine has no GPU driver (see scripts/setup_vulkan.sh).
$(VULKAN)/lvp_icd.json:
	bash scripts/setup_vulkan.sh $(VULKAN)

test: setup
	$(PY) -m pytest -q

demo: setup
	$(VENV)/bin/magic-demo

# Regenerate the small datasets shipped in datasets/ (see datasets/README.md).
datasets: setup
	rm -rf datasets/pickcube_state datasets/pickcube_rgb
	$(VENV)/bin/magic-collect --task=PickCube-v1 --num_demos=50 --obs=state --output=datasets/pickcube_state --repo_id=local/pickcube_state --seed=0
	$(VENV)/bin/magic-collect --task=PickCube-v1 --num_demos=4 --obs=rgb --output=datasets/pickcube_rgb --repo_id=local/pickcube_rgb --seed=0

clean:
	rm -rf $(VENV) $(VULKAN) outputs .pytest_cache
