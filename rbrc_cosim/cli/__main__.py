from rbrc_cosim.cli import main

main()
