# gyrostab: every target bootstraps the project's own virtual environment first.
PYTHON  ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed-stamp
BUILD   ?= build
JOBS    ?= 2

.PHONY: all demo test verilog ise report fly fmax formal bench tables study clean distclean venv

all: demo

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

## demo: the user-visible outputs (Verilog of every block, the ISE project, the report, a
## simulated flight: hover and doublets on the bit-accurate model)
demo: verilog ise report fly
	@echo "demo outputs: $(BUILD)/verilog/ $(BUILD)/ise/ $(BUILD)/report/resources.md $(BUILD)/fly/"

## fly: a short hover + doublet flight with the controller's model in the loop (plots, log)
fly: $(STAMP)
	$(BIN)/gyrostab fly hover-doublet --out $(BUILD)/fly

## test: the whole test suite
test: $(STAMP)
	$(BIN)/python -m pytest -n $(JOBS) --dist loadgroup -q --durations=15

## verilog: Verilog of every registered block under build/verilog/
verilog: $(STAMP)
	$(BIN)/gyrostab verilog --out $(BUILD)/verilog

## ise: the ISE 14.7 project for the Spartan-3 Starter Board under build/ise/ (not run)
ise: $(STAMP)
	$(BIN)/gyrostab ise --out $(BUILD)/ise

## report: Yosys synth_xilinx -family xc3s resource report under build/report/
report: $(STAMP)
	$(BIN)/gyrostab report --out $(BUILD)/report

## fmax: the whole system routed on ECP5 by nextpnr: an Fmax proxy (not a Spartan-3 figure)
fmax: $(STAMP)
	$(BIN)/gyrostab fmax --out $(BUILD)/fmax

## formal: the formal proofs of the ESC outputs (SymbiYosys, k-induction); also run by make test
formal: $(STAMP)
	$(BIN)/gyrostab formal --out $(BUILD)/formal

## study: the paper's Figs. 6, 7, 9 and 10 (plots and tables in build/study/)
study: $(STAMP)
	$(BIN)/gyrostab study mantissa --out $(BUILD)/study
	$(BIN)/gyrostab study drift --out $(BUILD)/study
	$(BIN)/gyrostab study montecarlo --out $(BUILD)/study

## tables: the paper's tables reproduced so far (Table 2: rounding of the GX1 time scale factor;
## Table 1 comes from a log: gyrostab allan LOG; Table 3 is make report)
tables: $(STAMP)
	$(BIN)/gyrostab study timescale

## bench: throughput benchmarks (model operations per second)
bench: $(STAMP)
	$(BIN)/gyrostab bench

clean:
	rm -rf $(BUILD) .pytest_cache

distclean: clean
	rm -rf $(VENV) *.egg-info
