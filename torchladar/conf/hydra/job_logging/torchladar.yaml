# torchladar's job logging (selected in config.yaml): the records of the "torchladar" logger (the
# plan, the link budget, the report, warnings) go to the console as the message alone (a warning
# as "WARNING: ...") and, with a timestamp, to <run dir>/app.log.
#
#   python -m torchladar hydra.verbose=torchladar                  # also DEBUG (the composed config)
#   python -m torchladar hydra.job_logging.root.level=WARNING      # warnings only
#   python -m torchladar hydra/job_logging=default                 # Hydra's own: timestamps on the console too
version: 1
formatters:
  console:
    (): torchladar.logs.ConsoleFormatter
  file:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: console
    stream: ext://sys.stdout
  file:
    class: logging.FileHandler
    formatter: file
    # absolute file path
    filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
root:
  level: INFO
  handlers: [console, file]
disable_existing_loggers: false
