from vatc.cli import main

main()
