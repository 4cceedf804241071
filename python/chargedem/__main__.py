from chargedem.cli import main

main()
